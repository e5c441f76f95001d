-- farm store, schema version 7: learner diagnostics, one row per PPO/APPO update and one
-- per `sac.log_every` SAC env steps (docs/STORE.md). A learner's own columns are filled,
-- the other learner's are NULL; so is a value that is undefined (explained variance of
-- constant returns). Jobs finished before this version have no rows.

CREATE TABLE updates (
    job                TEXT NOT NULL REFERENCES jobs(key),
    update_index       INTEGER NOT NULL,    -- 0-based record index
    env_steps          INTEGER NOT NULL,    -- training env steps at the record
    learner            TEXT NOT NULL CHECK (learner IN ('ppo', 'sac')),
    -- PPO and APPO (CleanRL's names)
    policy_loss        REAL,
    value_loss         REAL,
    entropy            REAL,
    approx_kl          REAL,                -- mean((r - 1) - log r), last minibatch
    old_approx_kl      REAL,                -- mean(-log r), last minibatch
    clip_fraction      REAL,                -- mean over minibatch steps of P(|r - 1| > eps)
    explained_variance REAL,
    grad_norm          REAL,                -- mean norm before max_grad_norm clipping
    learning_rate      REAL,
    clip               REAL,                -- the clip bound eps used
    epochs             INTEGER,             -- epochs run before target_kl stopped them
    minibatches        INTEGER,
    -- SAC (means over the gradient steps since the previous row)
    qf1_loss           REAL,
    qf2_loss           REAL,
    actor_loss         REAL,
    alpha              REAL,
    alpha_loss         REAL,
    mean_q             REAL,
    mean_log_prob      REAL,
    gradient_steps     INTEGER,
    actor_steps        INTEGER,
    PRIMARY KEY (job, update_index)
);
