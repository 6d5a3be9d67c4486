"""``composed``: plant, controller and monitor in one process on one executor (``sdfric loop --composed``).

The same three nodes as the three executables, with the same parameters (one
params file, ``/**``), the same topics and the same lockstep: only the process
boundaries are gone, so a sample costs no process switch and no cross-process
transport (Fast DDS delivers between the nodes of one participant in-process).
The trajectory is the one of ``sdfric simulate``, sample for sample.  The monitor
takes the plant's serialized states directly (the same bytes, in order, as rclcpp's
intra-process delivery would hand them over) and estimates them in batches; every
other node still sees ``/joint_states``.

    ros2 run sdfric_ros composed --ros-args --params-file config/point_A.yaml
"""

from __future__ import annotations

import sys

from sdfric_ros.ros.params import CONTROLLER, MONITOR, PLANT
from sdfric_ros.ros.node import startup_checks
from sdfric_ros.ros.runtime import run

__all__ = ["main"]


def _nodes(argv) -> list:
    from sdfric_ros.ros.controller import ControllerNode
    from sdfric_ros.ros.monitor import MonitorNode
    from sdfric_ros.ros.plant import PlantNode
    # the readers first: the plant then finds them in the graph at once
    controller, monitor = ControllerNode(), MonitorNode(in_process_states=True)
    plant = PlantNode()
    plant.add_state_listener(monitor.take_state)  # the monitor takes the plant's bytes without the middleware
    return [controller, monitor, plant]


def main(args: list[str] | None = None) -> int:
    names = tuple(dict.fromkeys((*PLANT, *CONTROLLER, *MONITOR)))
    return run("composed", _nodes, args, prepare=startup_checks("composed", names))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
