"""The kinematics layer: one configuration's frame placements and Jacobians, and their algebra.

- :mod:`pinodual.kinematics.state`: :class:`~pinodual.kinematics.state.KinematicState`,
  the placements and ``LOCAL_WORLD_ALIGNED`` Jacobians of named frames at one q;
- :mod:`pinodual.kinematics.frames`: the pose of any frame in any other and its
  Jacobian (the paper's eq. 2 for the relative task);
- :mod:`pinodual.kinematics.spatial`: skew matrices and twist changes;
- :mod:`pinodual.kinematics.kernels`: their compiled (numba) kernels.

It depends on Pinocchio, numpy and numba, and of pinodual only on
:mod:`pinodual.exceptions` and :mod:`pinodual._validate`: :mod:`pinodual.models`
and :mod:`pinodual.control` build on it (``tests/test_architecture.py`` checks that).
Nothing is imported here, so importing one module does not load the others.
"""
