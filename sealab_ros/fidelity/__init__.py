"""The three papers' results reproduced beside ours (issue 7): one module per paper.

- :mod:`.fridsma`: paper 001, the Fridsma planing hull with a spring-mounted cabin.
- :mod:`.rescue`: paper 002, the rescue catamaran with a suspended, articulated platform.
- :mod:`.sealab`: paper 000, the SEALAB three-wing jumping vehicle.

Each module has ``run(out_dir, quick=False) -> PaperResult``; :mod:`.runner` runs them and
writes the tables (Markdown, CSV) and the PNGs; ``sealab fidelity`` is its command line.
"""
