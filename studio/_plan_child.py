"""Preloaded by the planning forkserver (:func:`studio.plan_service._context`): imports the planners
and compiles their kernels once, so every forked planning child starts ready. Imported only there."""

from spraypath.studio.plan_service import _warm_up

_warm_up()
