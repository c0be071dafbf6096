"""Innovization: from the optimizer's Pareto sets to speed -> kinematics laws (ROS-free).

Modules: ``runs`` (load run directories and bags), ``front`` (merge both experiments into the
U-shaped front), ``polyfit`` (polynomial fits and degree selection), ``models`` (one model per
gene), ``report`` and ``figures`` (outputs), ``analyze`` (the pipeline), ``baseline``
(single-objective runs at fixed speeds), ``paper`` (the paper's numbers), ``cli``.
"""
