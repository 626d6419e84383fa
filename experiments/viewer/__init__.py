"""Plans and flights as Rerun recordings (``.rrd``) for the Rerun viewer: the optional
``viewer`` extra (``pip install 'stlmission[viewer]'``); nothing here is imported unless a
command is given ``--rerun``."""
