"""The finished runs of one sweep of a farm store, read-only (docs/STORE.md): the
command-line part the per-run scripts (collapse_check.py, policy_sigma.py) share."""
import sqlite3
import sys


def finished_runs(doc: str):
    """(connection, runs) for `SCRIPT STORE SWEEP`, runs as (key, group, difficulty, seed)
    in manifest order, the group being the variant or else the algorithm; exits 2 with
    `doc` on other arguments and 1 when the sweep has no finished job."""
    if len(sys.argv) != 3:
        print(doc.strip(), file=sys.stderr)
        sys.exit(2)
    db, sweep = sys.argv[1], sys.argv[2]
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    runs = con.execute(
        """SELECT j.key, COALESCE(s.variant, j.algorithm), j.difficulty, j.seed
           FROM sweep_jobs s JOIN jobs j ON j.key = s.key
           WHERE s.sweep = ? AND j.status = 'done' ORDER BY s.position""",
        (sweep,),
    ).fetchall()
    if not runs:
        print(f"no finished jobs in sweep {sweep!r} of {db}", file=sys.stderr)
        sys.exit(1)
    return con, runs
