"""LeRobot policy types of this package (each a configuration_/modeling_/processor_ folder)."""
