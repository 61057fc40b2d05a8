"""The compiled code (numba), the bottom layer of the package: the cascade kernel
(:mod:`.cascade`), the row kernels (:mod:`.rows`), MuJoCo's C functions called from them
(:mod:`.mujoco_c`) and how the kernels are built, cached and loaded (:mod:`.build`).

Nothing here imports a layer above it (``pyproject.toml``'s import contract). Imports nothing
on purpose: numba is imported only when the compiled core is loaded.
"""
