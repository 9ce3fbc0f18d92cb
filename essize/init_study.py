"""The commented template study written by ``essize init`` (its numbers are those of the
bundled example metro, sourced in data/README.md; replace them with your line's)."""

TEMPLATE = """\
# essize study template (essize init). Units are in every key name. Check it with
#   essize validate study.yaml
# and run the whole pipeline with
#   essize run study.yaml --out report
name: my-line
description: a four-station line to start from; replace the numbers with your own

train:
  preset: lu-2009-stock            # data/trains; any key below overrides the preset
  # mass_t: 197.3                  # tare mass [t]
  # passenger_capacity: 1128
  # max_acceleration_mps2: 1.3

line:
  dwell_s: 30                      # default dwell at every station [s]
  stations:
    - {name: West, km: 0.0}
    - {name: Market, km: 1.3}
    - {name: Centre, km: 2.6, dwell_s: 45}
    - {name: East, km: 4.0}
  gradients:                       # permille (or gradient_deg), up direction; mirrored down
    - {from_km: 0.0, to_km: 2.0, gradient_permille: 0.0}
    - {from_km: 2.0, to_km: 2.6, gradient_permille: -20.0}
    - {from_km: 2.6, to_km: 4.0, gradient_permille: 5.0}
  speed_limits:
    - {from_km: 0.0, to_km: 4.0, v_max_kmh: 80}

timetable:
  turnaround_s: 180                # at each terminal [s]
  mode: steady_state               # or day (every train over the whole day)
  periods:
    - {name: peak, start_hhmm: "07:00", end_hhmm: "10:00", headway_s: 150, load_factor: 0.6}
    - {name: off-peak, start_hhmm: "10:00", end_hhmm: "16:00", headway_s: 300,
       load_factor: 0.3}

supply:
  nominal_voltage_v: 750           # EN 50163
  regen_max_voltage_v: 900         # trains regenerate up to this, then burn
  full_power_min_voltage_v: 500    # below this, traction is curtailed
  conductors: {positive_ohm_per_km: 0.013, return_ohm_per_km: 0.015}   # steel rail, 2 x 60E1
  # each substation's source: a rating plate (rectifier_rating), transformer data
  # (rectifier: {secondary_voltage_v, leakage_inductance_mh, ...}) or U_0 and R_s directly
  # (no_load_voltage_v, source_resistance_ohm, optional loss_resistance_ohm)
  substations:
    - {name: SS West, km: 0.0, rectifier_rating: {groups: 2, group_rating_kw: 3000,
       rated_voltage_v: 750, regulation_pct: 6.0, efficiency_pct: 98.5, duty_class: VI}}
    - {name: SS East, km: 4.0, rectifier_rating: {groups: 2, group_rating_kw: 3000,
       rated_voltage_v: 750, regulation_pct: 6.0, efficiency_pct: 98.5, duty_class: VI}}
  # cross_bonds_km: [2.0]          # track paralleling posts between substations

scenarios:                         # kinds of service day over the year
  - {name: weekday, days_per_year: 248}
  - {name: weekend, days_per_year: 112, load_factor_scale: 0.65}
  - {name: SS East out, days_per_year: 5, out_of_service: [SS East]}   # an N-1 outage

sizing:
  # ess_sites: [Centre]            # default: every station
  # inverter_sites: [SS West]      # default: every substation
  technologies:                    # data/technologies; keys override the preset
    - {preset: supercapacitor}
    - {preset: li-ion}
  inverter: {cost_eur_per_kw: 340, efficiency: 0.97, life_years: 25}
  energy_price_eur_per_kwh: 0.087
  discount_rate: 0.07
  project_life_years: 20
  alternatives: [none, ess, reversible, both]
"""
