"""Robots outside the JAX graph, beside the host loop: host-side environments in gymnasium's
conventions (`hostenv`: the MJX robot stepped from Python, PyBullet's Minitaur), the
asynchronous controller on a virtual or the wall clock (`realtime`), and learning on such a robot
(`external.HostRobotJob`, a job of the one host loop)."""
