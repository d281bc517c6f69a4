"""Training checkpoints written atomically: :class:`AtomicCheckpointCallback`."""
from __future__ import annotations

from stable_baselines3.common.callbacks import CheckpointCallback

from .run_folder import save_model, save_vecnormalize, write_atomic


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's ``CheckpointCallback`` (the same arguments, ``save_freq`` in calls of the callback,
    one per ``env.step()`` of all ``n_envs``; the same file names,
    ``<name_prefix>_[replay_buffer_|vecnormalize_]<timesteps>_steps.{zip,pkl}``) with each file
    written atomically (``agents.run_folder.write_atomic``): a kill or an error while saving
    leaves no part of a file under its name. The replay buffer and the ``VecNormalize``
    statistics are written before the model, so a checkpoint's model file is there only once the
    files saved with it are."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                path = self._checkpoint_path("replay_buffer_", extension="pkl")
                write_atomic(path, self.model.save_replay_buffer)
                self._saved("model replay buffer", path)
            vecnormalize = self.model.get_vec_normalize_env() if self.save_vecnormalize else None
            if vecnormalize is not None:
                path = self._checkpoint_path("vecnormalize_", extension="pkl")
                save_vecnormalize(vecnormalize, path)
                self._saved("model VecNormalize", path)
            path = self._checkpoint_path(extension="zip")
            save_model(self.model, path)
            self._saved("model checkpoint", path)
        return True

    def _saved(self, what: str, path: str) -> None:
        if self.verbose >= 2:
            print(f"Saving {what} to {path}")
