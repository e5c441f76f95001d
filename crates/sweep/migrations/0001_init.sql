-- farm store, schema version 1. Documented in docs/STORE.md; readable by pandas/R as is.

CREATE TABLE sweeps (
    name          TEXT PRIMARY KEY,
    description   TEXT NOT NULL,
    manifest      TEXT NOT NULL,            -- the manifest as given
    manifest_hash TEXT NOT NULL,
    created_at    TEXT NOT NULL
);

CREATE TABLE jobs (
    key           TEXT PRIMARY KEY,         -- hash of the canonical resolved config
    algorithm     TEXT NOT NULL,
    env           TEXT NOT NULL,
    difficulty    TEXT,                     -- AUV only
    arms          TEXT,                     -- APPO only: arm set name or JSON list
    seed          INTEGER NOT NULL,
    config        TEXT NOT NULL,            -- resolved RunConfig, JSON
    status        TEXT NOT NULL DEFAULT 'pending'
                  CHECK (status IN ('pending', 'running', 'done', 'failed')),
    attempts      INTEGER NOT NULL DEFAULT 0,
    owner         TEXT,                     -- host:pid:start of the process running it
    heartbeat     REAL,                     -- unix seconds of the owner's last sign of life
    error         TEXT,
    started_at    REAL,
    finished_at   REAL,
    env_steps     INTEGER,
    episodes      INTEGER,
    farm_version  TEXT
);

-- A job belongs to every sweep whose manifest expands to it (keys are config hashes).
CREATE TABLE sweep_jobs (
    sweep    TEXT NOT NULL REFERENCES sweeps(name),
    key      TEXT NOT NULL REFERENCES jobs(key),
    position INTEGER NOT NULL,              -- order in the manifest's expansion
    variant  TEXT,
    axes     TEXT NOT NULL,                 -- JSON object: grid path -> value
    PRIMARY KEY (sweep, key)
);

CREATE TABLE episodes (
    job             TEXT NOT NULL REFERENCES jobs(key),
    episode         INTEGER NOT NULL,
    env_steps       INTEGER NOT NULL,
    episode_return  REAL NOT NULL,
    length          INTEGER NOT NULL,
    outcome         TEXT NOT NULL,
    term0           REAL NOT NULL,          -- reward terms, named by the env
    term1           REAL NOT NULL,
    term2           REAL NOT NULL,
    targets_reached INTEGER NOT NULL,
    PRIMARY KEY (job, episode)
);

CREATE TABLE evaluations (
    job         TEXT NOT NULL REFERENCES jobs(key),
    update_index INTEGER NOT NULL,
    env_steps   INTEGER NOT NULL,
    mean_return REAL NOT NULL,
    std_return  REAL NOT NULL,
    episodes    INTEGER NOT NULL,
    eval_steps  INTEGER NOT NULL,
    PRIMARY KEY (job, update_index)
);

CREATE TABLE bandit_pulls (
    job          TEXT NOT NULL REFERENCES jobs(key),
    update_index INTEGER NOT NULL,
    arm          INTEGER NOT NULL,
    clip         REAL NOT NULL,
    reward       REAL NOT NULL,
    arm_values   TEXT NOT NULL,             -- JSON list, null for untried arms
    arm_counts   TEXT NOT NULL,             -- JSON list
    PRIMARY KEY (job, update_index)
);

CREATE TABLE summaries (
    job             TEXT PRIMARY KEY REFERENCES jobs(key),
    last100_mean    REAL NOT NULL,
    last100_var     REAL NOT NULL,
    success_rate    REAL NOT NULL,
    collision_rate  REAL NOT NULL,
    episodes        INTEGER NOT NULL,
    env_steps       INTEGER NOT NULL,
    eval_steps      INTEGER NOT NULL,
    wall_seconds    REAL NOT NULL
);

CREATE INDEX jobs_by_status ON jobs(status);
CREATE INDEX sweep_jobs_by_key ON sweep_jobs(key);
