-- A finished job's best 100-episode success rate, kept with its summary so that readers
-- (`status`, `report`, `plot`) need not scan every episode of a sweep: at 10,000 jobs of
-- 1000 episodes that scan was 35 s of every command (issue 15). Jobs finished before this
-- migration get it here, from their episodes, with the definition Summary::of uses: the
-- most goals in any 100 consecutive episodes, over 100 (over all of them if fewer).
ALTER TABLE summaries ADD COLUMN best100_success REAL;

UPDATE summaries SET best100_success = (
    SELECT MAX(goals) * 1.0 / MIN(100, MAX(n)) FROM (
        SELECT e.episode,
               SUM(e.outcome = 'goal') OVER (ORDER BY e.episode
                   ROWS BETWEEN 99 PRECEDING AND CURRENT ROW) AS goals,
               COUNT(*) OVER () AS n
        FROM episodes e WHERE e.job = summaries.job)
    WHERE episode >= MIN(100, n) - 1);
