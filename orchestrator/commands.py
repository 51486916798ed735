"""Further ``mdof`` commands register themselves on import (run, design, study, ...)."""
