"""A robot in the loop: when a robot commits to a prediction (``rules``), a simulated arm that
brings the part to the target the person reaches for (``robot``, ``simulation``), and what acting
on the predictions gains it (``scores``), offline and over DDS. Pure: no rclpy."""
