-- farm store, schema version 2: the final policy's paths on the run's evaluation layouts
-- (the paper's Fig. 4). Jobs finished under version 1 simply have none.

CREATE TABLE trajectories (
    job             TEXT NOT NULL REFERENCES jobs(key),
    layout          INTEGER NOT NULL,       -- evaluation layout index, 0-based
    outcome         TEXT NOT NULL,
    episode_return  REAL NOT NULL,
    targets_reached INTEGER NOT NULL,
    site            TEXT NOT NULL,          -- JSON: size, obstacles, l_safe, l_max, start, targets
    path            TEXT NOT NULL,          -- JSON list of [x, y], the start first, one per step
    PRIMARY KEY (job, layout)
);
