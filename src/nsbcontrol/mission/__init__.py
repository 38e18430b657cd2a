"""Mission files: the schema, the YAML loader and the shipped example missions."""

from .loader import dump_mission, load_example, load_mission, loads_mission, parse_mission
from .schema import Mission
from .shipped import example_names, example_text

__all__ = ["Mission", "dump_mission", "example_names", "example_text", "load_example",
           "load_mission", "loads_mission", "parse_mission"]
