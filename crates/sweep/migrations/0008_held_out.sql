-- farm store, schema version 8: a finished job's final policy evaluated on layouts it
-- never trained on (`farm eval --held-out OFFSET --store`, docs/STORE.md). One evaluation
-- per job and layout seed (the run's seed + OFFSET), one row per deterministic episode.
-- Jobs finished before this version, or never evaluated, have none.

CREATE TABLE held_out_episodes (
    job            TEXT NOT NULL REFERENCES jobs(key),
    layout_seed    INTEGER NOT NULL,        -- seed of the layout stream: run seed + offset
    episode        INTEGER NOT NULL,        -- 0-based
    episode_return REAL NOT NULL,
    outcome        TEXT NOT NULL,
    numerics       INTEGER NOT NULL,        -- farm::NUMERICS_REVISION that evaluated it
    PRIMARY KEY (job, layout_seed, episode)
);
