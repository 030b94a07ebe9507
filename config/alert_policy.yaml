# Example alert policy for danger_alert (-p alert_policy:=config/alert_policy.yaml), KARD
# class names as in config/mhstp.yaml's danger_labels. Every key is optional; a class not
# listed gets `default`, a listed class inherits from `default` what it does not set.
# Severities: info < low < medium < high < critical. Below min_confidence an alert still
# goes out, with low_confidence_severity. debounce_s / cooldown_s (stream clock, s): a
# repeat of the same body's class that starts this soon after the open / acknowledged
# alert's end is folded into it (event "repeated") instead of raising a new alert.
# The values are examples, not tuned on data: choose them for your ward.
schema: 1
default: {severity: high, min_confidence: 0.0, low_confidence_severity: medium,
          debounce_s: 2.0, cooldown_s: 30.0}
classes:
  bend: {severity: medium, min_confidence: 0.5, low_confidence_severity: low}
  sit_down: {severity: medium}
  stand_up: {severity: high}
