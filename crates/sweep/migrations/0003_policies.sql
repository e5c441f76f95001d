-- farm store, schema version 3: each finished job's final policy, so it can be evaluated
-- or drawn later (`farm eval`, `farm env render --policy-from-job`). The blob format is
-- in docs/STORE.md. Jobs finished under earlier versions simply have none.

CREATE TABLE policies (
    job    TEXT PRIMARY KEY REFERENCES jobs(key),
    format INTEGER NOT NULL,                -- the blob format version
    policy BLOB NOT NULL                    -- FARMPOL\0 | format | header length | JSON header | f32 LE params
);
