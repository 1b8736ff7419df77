"""hmpc's own key-pose choreographies (YAML), read by ``hmpc choreo`` and ``hmpc dance``."""
