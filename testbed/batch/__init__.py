"""Many runs: scenarios x seeds x resolvers on local processes or Ray, resumable, summarised.

spec.py (the runs and their settings), execute.py (one run in a worker), resume.py (what is done,
what to run again and why; the summary), local.py and ray_backend.py (the backends), runner.py
(`run_batch`).
"""

from testbed.batch.execute import execute, execute_timed, failed_metrics
from testbed.batch.resume import REASONS, ResumePlan, pending, plan_resume, read_result, write_summary
from testbed.batch.runner import BatchResult, run_batch
from testbed.batch.spec import BACKENDS, RESOLVERS, RunSpec, parse_seeds, plan_batch, run_stem

__all__ = ["BACKENDS", "REASONS", "RESOLVERS", "BatchResult", "ResumePlan", "RunSpec", "execute", "execute_timed",
           "failed_metrics", "parse_seeds", "pending", "plan_batch", "plan_resume", "read_result", "run_batch",
           "run_stem", "write_summary"]
