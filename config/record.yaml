# accompany_ros recorder parameters (topics are command-line options: record --topics ...).
record:
  ros__parameters:
    duration: 0.0  # s, stop after this long, 0 = until SIGINT
    output: ""  # bag folder to create, "" = bags/rec_<time>
    flush_period: 0.5  # s, MCAP chunk closed and flushed this often (bounds loss on SIGKILL)
