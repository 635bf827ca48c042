"""drakevs: visual servo control on Drake (IBVS, PBVS, 2.5D, Kermorgant-Chaumette 2011 and the weighted hybrid).

`drakevs.add_visual_servo(builder, task, config)` adds the vision chain to your own DiagramBuilder;
`drakevs.VisualServo` is the control law alone, for a loop of your own; `drakevs.runner.run(task, config)` runs a
whole closed loop. Imported on first use, so `import drakevs` (and
drakevs.core) needs no pydrake.
"""
__version__ = "0.1.0"

_LAZY = {"add_visual_servo": "drakevs.builders", "VisualServoPorts": "drakevs.builders",
         "VisualServo": "drakevs.servo"}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'drakevs' has no attribute {name!r}")
