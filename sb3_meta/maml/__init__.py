from sb3_meta.maml.maml import MAML
from sb3_meta.maml.policies import MetaPolicy, MlpPolicy

__all__ = ["MAML", "MetaPolicy", "MlpPolicy"]
