"""The steppers: ``fast``, the Taichi kernel (the plain scipy reference is ``taichi_ocl.reference``)."""
