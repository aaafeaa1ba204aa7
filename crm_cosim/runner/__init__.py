"""Scenarios run and replayed: the composition root over the lower layers.

``run_scenario`` (`run`) builds plants, controllers and observers from a validated
scenario and runs its phases; ``load_replay`` (`replay`) rebuilds a run from its
log. Both feed the same arrays to the same summary (`summary`) and figures
(`plots`). Modules: `data` (windows and columns), `build` (scenario
tables → objects), `fitting`, `model_log`, `observers`,
`baseline` (the unforced run).
"""

from crm_cosim.runner.replay import Replay, load_replay, refit
from crm_cosim.runner.run import RunResult, default_log_path, run_scenario
from crm_cosim.runner.summary import format_summary

__all__ = ["Replay", "RunResult", "default_log_path", "format_summary", "load_replay",
           "refit", "run_scenario"]
