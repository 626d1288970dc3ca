"""The experiment file format, typed: values, registries, specifications and builders.

- :mod:`~pinodual.study.spec.values`: the checks of single values and tables;
- :mod:`~pinodual.study.spec.registry`: :class:`~pinodual.study.spec.registry.Registry`;
- :mod:`~pinodual.study.spec.targets`, :mod:`~pinodual.study.spec.tasks`,
  :mod:`~pinodual.study.spec.constraints`, :mod:`~pinodual.study.spec.gains`: the
  registries of target kinds, task types, constraint types and gain providers;
- :mod:`~pinodual.study.spec.robot`, :mod:`~pinodual.study.spec.sections`,
  :mod:`~pinodual.study.spec.format1`: the robot, the shared sections, the first format;
- :mod:`~pinodual.study.spec.experiment`: files read into checked configurations and
  :class:`~pinodual.study.spec.experiment.ExperimentSpec`;
- :mod:`~pinodual.study.spec.build`: the robot, stack and run of a configuration.

:mod:`pinodual.study.experiments` gathers the names most callers need.
"""
