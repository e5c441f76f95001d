-- Claims walk a sweep's jobs in manifest order from where the last claim stopped, so a
-- claim costs the same at job 10 and at job 100,000 (docs/STORE.md, "Rules").
CREATE INDEX sweep_jobs_by_position ON sweep_jobs(sweep, position);
