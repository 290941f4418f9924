"""The compiled simulator: the only package of the project that uses numba.

Modules, from the bottom up (each imports only those above it):

- :mod:`~quad_env.sim.jit`: the compiler settings (every kernel's decorator), twins of a kernel compiled with other
  settings, direct entry points, the threads;
- :mod:`~quad_env.sim.layout`: the memory layout, every packed buffer as named fields generated from one list;
- :mod:`~quad_env.sim.so3`, :mod:`~quad_env.sim.inertia`, :mod:`~quad_env.sim.references`,
  :mod:`~quad_env.sim.metrics`, :mod:`~quad_env.sim.actuators`: each equation once, on one vector or matrix (or on
  tuples of floats), with its paper equation number, and batch loops for the numpy layer;
- :mod:`~quad_env.sim.integrator`: the RKMK4 step and the plant's control step (the hot loop);
- :mod:`~quad_env.sim.step`: the env's control step (plant, observation, reward, termination) in one call.

The readable numpy layer (``quad_env.so3``, ``inertia``, ``references``, ``metrics``, ``dynamics``, ``core``) calls
these; nothing here imports it. ``docs/architecture.md`` in the repository explains the layers and how to add a plant
feature.
"""
