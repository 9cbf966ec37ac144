//! SI units known to the modelDescription generator (`<UnitDefinitions>`).
//! Every unit is coherent SI (factor 1), given by its base-unit exponents.

/// A unit and its exponents of the SI base units kg, m, s, A (and rad for angles).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unit {
    pub name: &'static str,
    pub kg: i8,
    pub m: i8,
    pub s: i8,
    pub a: i8,
    pub rad: i8,
}

const fn u(name: &'static str, kg: i8, m: i8, s: i8, a: i8, rad: i8) -> Unit {
    Unit {
        name,
        kg,
        m,
        s,
        a,
        rad,
    }
}

/// The units any FMU of this project may use.
pub const UNITS: &[Unit] = &[
    u("1", 0, 0, 0, 0, 0),
    u("kg", 1, 0, 0, 0, 0),
    u("m", 0, 1, 0, 0, 0),
    u("s", 0, 0, 1, 0, 0),
    u("A", 0, 0, 0, 1, 0),
    u("m/s", 0, 1, -1, 0, 0),
    u("m/s2", 0, 1, -2, 0, 0),
    u("m/s3", 0, 1, -3, 0, 0),
    u("A/s", 0, 0, -1, 1, 0),
    u("N", 1, 1, -2, 0, 0),
    u("N/m", 1, 0, -2, 0, 0),
    u("kg/s", 1, 0, -1, 0, 0),
    u("V", 1, 2, -3, -1, 0),
    u("V/s", 1, 2, -4, -1, 0),
    u("V/s2", 1, 2, -5, -1, 0),
    u("Ohm", 1, 2, -3, -2, 0),
    u("H", 1, 2, -2, -2, 0),
    u("N.m2/A2", 1, 3, -2, -2, 0),
    u("rad/s", 0, 0, -1, 0, 1),
    u("1/s", 0, 0, -1, 0, 0),
    u("1/s2", 0, 0, -2, 0, 0),
    u("1/s3", 0, 0, -3, 0, 0),
    u("1/V2", -2, -4, 6, 2, 0),
    u("W", 1, 2, -3, 0, 0),
    u("J", 1, 2, -2, 0, 0),
    u("V2.s", 2, 4, -5, -2, 0),
];

pub fn find(name: &str) -> Option<&'static Unit> {
    UNITS.iter().find(|u| u.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_units_are_consistent() {
        let get = |n| *find(n).unwrap();
        // N = kg m s^-2; N/m = kg s^-2; V = W/A; Ohm = V/A; H = Ohm s; N m^2/A^2 = H m.
        let n = get("N");
        assert_eq!((n.kg, n.m, n.s, n.a), (1, 1, -2, 0));
        let w = get("W");
        let v = get("V");
        assert_eq!((v.kg, v.m, v.s, v.a), (w.kg, w.m, w.s, w.a - 1));
        let ohm = get("Ohm");
        assert_eq!((ohm.kg, ohm.m, ohm.s, ohm.a), (v.kg, v.m, v.s, v.a - 1));
        let h = get("H");
        assert_eq!((h.kg, h.m, h.s, h.a), (ohm.kg, ohm.m, ohm.s + 1, ohm.a));
        let coil_a = get("N.m2/A2");
        assert_eq!(
            (coil_a.kg, coil_a.m, coil_a.s, coil_a.a),
            (h.kg, h.m + 1, h.s, h.a)
        );
        // names unique
        for (i, a) in UNITS.iter().enumerate() {
            assert!(
                UNITS[..i].iter().all(|b| b.name != a.name),
                "{} twice",
                a.name
            );
        }
    }
}
