"""Indoor teleoperation (Gao et al. 2016): scenarios, MuJoCo model, semantics, tasks, env."""

from sa_gym.envs.indoor.env import IndoorTeleopEnv
from sa_gym.envs.indoor.scenario import Scenario, load_scenario, random_scenario
from sa_gym.envs.indoor.tasks import TASK_CODES, TASK_NAMES, TaskParams

__all__ = ["IndoorTeleopEnv", "Scenario", "TASK_CODES", "TASK_NAMES", "TaskParams", "load_scenario", "random_scenario"]
