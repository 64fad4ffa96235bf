"""The omni_gym environments, one per file (imported lazily by ``gymnasium.make``)."""
