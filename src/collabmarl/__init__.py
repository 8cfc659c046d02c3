"""COLLAB-MARL: coalition labeling and structural entropy for cooperative MARL."""

from collabmarl.errors import CollabError

__all__ = ["CollabError"]
__version__ = "0.1.0"
