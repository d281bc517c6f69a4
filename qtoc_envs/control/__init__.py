"""Compiled pieces of the thesis's controllers that the envs themselves need.

The ``command="torque"`` mode runs the thesis's inner torque (and flux) loop inside the env
(:mod:`qtoc_envs.control.inner`), so the env package holds the loop's predictive models
(:mod:`~qtoc_envs.control.predict`), the CS-/FS-MPC pieces (:mod:`~qtoc_envs.control.mpc`) and
the DI SQTOC of the IM flux loop (:mod:`~qtoc_envs.control.sqtoc`). ``baselines`` builds its
policies from these same functions (one source of truth for each formula), while the env
package never imports ``baselines``.
"""
