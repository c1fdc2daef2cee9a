"""The applications around the law: YAML configuration (``config``), scenario references
(``scenario``), the in-process simulation (``sim``), the offboard controller process
(``offboard``), the two-process flight (``fly``), the benchmark (``bench``), metrics and
logs (``metrics``), the tracking plot (``plot``) and the command line (``cli``)."""
