"""Beyond one route: tasks over road networks and regions on a dask.distributed cluster.

:mod:`geoloc_studio.scale.cluster` opens the cluster (a ``LocalCluster`` of one-thread workers, or
an existing scheduler) and runs a list of tasks with progress; :mod:`geoloc_studio.scale.tiles`
keeps each task's result in its own file so that an interrupted run resumes. dask is imported
only by those modules, only when a network or region is computed.
"""
