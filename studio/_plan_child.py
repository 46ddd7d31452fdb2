"""Preloaded by the planning forkserver (:func:`studio.planning._context`): imports the planners
and compiles their kernels once, so every forked planning child starts ready. Imported only there."""

from studio.planning import _warm_up

_warm_up()
