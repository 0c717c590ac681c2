"""The bench application: the real-time runner (``runner.run_bench``) and the fault episodes
(``episodes.run_episode``), above the stations, the controller, the supervisor and the scenarios."""
