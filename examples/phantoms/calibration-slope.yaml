# A sloped calibration phantom for the edge rule's next step (docs/localize.md, "Where it falls
# short"): a disc 12 mm across, flat-topped and walled like the calibration disc, under a
# surface that slopes by 3–10° across it, so the cover on its rim runs from 3.0 mm uphill to
# 1.6 mm downhill, like the kidney's (1.8–3.4 mm). Not a Table I phantom: a slope-aware edge
# rule can be calibrated here.
name: calibration-slope
surface: {kind: cylinder, size: [0.05, 0.04], radius: 0.1, axis: y, thickness: 0.015}
material: {youngs_modulus: 30.0e3, poisson_ratio: 0.49, friction: 0.3}
tumours:
  - shape: disc
    center: [0.012, 0.0]
    radius: 0.006
    depth: 0.0025
    height: 0.003
    youngs_modulus: 60.0e3
sensor: {noise_std: 0.003, rate_hz: 500}
