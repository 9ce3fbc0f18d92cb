# A plan for the example metro (configs/example-metro.yaml), as a vendor might offer it:
# one reversible substation and one supercapacitor ESS. `essize evaluate` simulates it in
# the study's network and values it (docs/cli.md, "essize evaluate"); `essize size --out
# DIR` writes the sizing's own plans in this schema to DIR/plans/.
inverters: [{site: SS1 Northgate, power_kw: 600, on_voltage_v: 823}]
ess: [{site: Mill Lane, technology: supercapacitor, energy_kwh: 3.3, power_kw: 830,
       charge_above_v: 823, discharge_below_v: 750}]
