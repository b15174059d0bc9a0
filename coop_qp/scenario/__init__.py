"""Task files: reading and checking them (:mod:`~coop_qp.scenario.task_file`), the initial
configuration by IK and the assembly of the objects that run a task."""

from coop_qp.scenario.task_file import DEFAULT_TASK, Scenario, find_task, known_tasks, load_scenario

__all__ = ["DEFAULT_TASK", "Scenario", "find_task", "known_tasks", "load_scenario"]
