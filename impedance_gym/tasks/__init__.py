"""The tasks: one module each (scene, kwargs, observation part, reward terms, success), registering itself.

:mod:`impedance_gym.tasks.base` holds what they share; every other module here is a built-in task,
imported (and so registered) by :func:`impedance_gym.registration.register_envs`.
"""
