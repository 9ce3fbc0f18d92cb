# a plan with storage and an inverter, for the regression record (essize evaluate)
inverters: [{site: SS1 Northgate, power_kw: 610, on_voltage_v: 823}]
ess: [{site: Mill Lane, technology: supercapacitor, energy_kwh: 3.3, power_kw: 830,
       charge_above_v: 823, discharge_below_v: 750}]
