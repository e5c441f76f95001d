-- farm store, schema version 10: population-based training (docs/SEARCH.md, "PBT").
-- Each member's lineage: the segment (job) it trained in each generation, whose
-- weights it started that generation from, and its score at the generation's end.
-- Written by `farm run` from the search's decisions, which are a function of the stored
-- rows; never read back to make them.
CREATE TABLE pbt_lineage (
    sweep         TEXT NOT NULL REFERENCES sweeps(name),
    member        INTEGER NOT NULL,
    generation    INTEGER NOT NULL,
    key           TEXT NOT NULL REFERENCES jobs(key),
    -- The member whose checkpoint this generation's segment started from (NULL: the
    -- member's own segment goes on), and that member's segment.
    parent_member INTEGER,
    parent_key    TEXT REFERENCES jobs(key),
    -- The metric at the generation's end, once every member reached it.
    score         REAL,
    PRIMARY KEY (sweep, member, generation)
);
CREATE INDEX pbt_lineage_key ON pbt_lineage(key);
