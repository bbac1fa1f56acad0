"""The interactive web lab (FastAPI + uvicorn + a plain-JS front end): ``cartseesaw lab``.

Needs the ``app`` extra: ``pip install 'cartseesaw[app]'``. See ``docs/lab.md``.
"""
