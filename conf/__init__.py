"""The packaged Hydra configs (installed as ``pipeline.conf``; the checkout keeps them in ``conf/``)."""
