-- farm store, schema version 9: adaptive searches (docs/STORE.md, docs/MANIFEST.md).
-- A search's trial runs only to the budget its rung allows, then pauses at a checkpoint
-- with its rows kept; promotion raises the budget and the trial continues from there.

-- The budget each trial of a search sweep may run to now, in the search's unit: set by
-- `farm run` from the search's decisions (a pure function of the stored rows).
CREATE TABLE trial_budgets (
    sweep   TEXT NOT NULL REFERENCES sweeps(name),
    key     TEXT NOT NULL REFERENCES jobs(key),
    unit    TEXT NOT NULL CHECK (unit IN ('episodes', 'env_steps')),
    budget  INTEGER NOT NULL,
    PRIMARY KEY (sweep, key)
);

-- A pending job stopped at a checkpoint because its search allowed no more: how far it
-- got. Its rows up to there are kept; claiming it again deletes the row with them.
CREATE TABLE pauses (
    job       TEXT PRIMARY KEY REFERENCES jobs(key),
    episodes  INTEGER NOT NULL,
    env_steps INTEGER NOT NULL
);
