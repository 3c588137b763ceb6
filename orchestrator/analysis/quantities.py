"""The statistics a run reports, their units and what each means (EN 50367:2012 Table 6 style;
`metrics.py` computes them)."""

QUANTITIES = ("mean", "std", "statistical_max", "statistical_min", "actual_max", "actual_min",
              "max_uplift_at_support_mm", "contact_loss_percent")
UNITS = {"mean": "N", "std": "N", "statistical_max": "N", "statistical_min": "N",
         "actual_max": "N", "actual_min": "N", "max_uplift_at_support_mm": "mm",
         "contact_loss_percent": "%"}
DEFINITIONS = {
    "mean": "mean contact force Fm over the evaluation section, of the force low-pass filtered "
            "at cutoff_hz (zero phase)",
    "std": "standard deviation sigma of the filtered contact force over the section",
    "statistical_max": "Fm + 3 sigma",
    "statistical_min": "Fm - 3 sigma",
    "actual_max": "largest filtered contact force in the section",
    "actual_min": "smallest filtered contact force in the section",
    "max_uplift_at_support_mm": "largest uplift of the contact wire at a steady arm (support) "
                                "in the section, above its static height",
    "contact_loss_percent": "share of the section's samples with zero (unfiltered) contact "
                            "force",
    "span_std": "the filtered contact force's standard deviation in each evaluated span, in "
                "order (N): its span-to-span scatter; two runs on the same spans compare span by "
                "span",
}
