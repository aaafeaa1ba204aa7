"""Scenarios run and replayed: the composition root over the lower layers.

``run_scenario`` (:mod:`.run`) builds plants, controllers and observers from a validated
scenario and runs its phases; ``load_replay`` (:mod:`.replay`) rebuilds a run from its
log. Both feed the same arrays to the same summary (:mod:`.summary`) and figures
(:mod:`.plots`). Modules: :mod:`.data` (windows and columns), :mod:`.build` (scenario
tables → objects), :mod:`.fitting`, :mod:`.model_log`, :mod:`.observers`,
:mod:`.baseline` (the unforced run).
"""

from crm_cosim.runner.replay import Replay, load_replay, refit
from crm_cosim.runner.run import RunResult, default_log_path, run_scenario
from crm_cosim.runner.summary import format_summary

__all__ = ["Replay", "RunResult", "default_log_path", "format_summary", "load_replay",
           "refit", "run_scenario"]
