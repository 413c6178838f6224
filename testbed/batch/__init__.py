"""Many runs: scenarios x seeds x resolvers on local processes or Ray, resumable, summarised."""

from testbed.batch.runner import (BACKENDS, RESOLVERS, BatchResult, RunSpec, execute, execute_timed,
                                  failed_metrics, parse_seeds, pending, plan_batch, run_batch, run_stem)

__all__ = ["BACKENDS", "RESOLVERS", "BatchResult", "RunSpec", "execute", "execute_timed", "failed_metrics",
           "parse_seeds", "pending", "plan_batch", "run_batch", "run_stem"]
