//! A bad URDF gets a typed error, never a panic.

use crate::support::*;
use arm::{Error, SerialChain};

fn chain(text: &str) -> Result<SerialChain, Error> {
    SerialChain::from_urdf(text, "world", "l8")
}

#[test]
fn unparsable_urdf_is_a_urdf_error() {
    for text in [
        "",
        "not xml at all",
        "<robot name=\"r\"><link name=\"a\"></robot>",
        "<robot><joint name=\"j\" type=\"revolute\"/></robot>",
    ] {
        assert!(
            matches!(chain(text), Err(Error::Urdf { .. })),
            "{text:?}: {:?}",
            chain(text)
        );
    }
    let bad_number = synthetic_urdf(|i, j| {
        if i == 2 {
            j.replace("velocity=\"2.62\"", "velocity=\"fast\"")
        } else {
            j
        }
    });
    assert!(matches!(chain(&bad_number), Err(Error::Urdf { .. })));
}

#[test]
fn missing_links_and_broken_chains() {
    let text = synthetic_urdf(|_, j| j);
    assert_eq!(
        SerialChain::from_urdf(&text, "world", "hand").unwrap_err(),
        Error::MissingLink {
            name: "hand".into()
        }
    );
    assert_eq!(
        SerialChain::from_urdf(&text, "nowhere", "l8").unwrap_err(),
        Error::MissingLink {
            name: "nowhere".into()
        }
    );
    // l8 is not below l3's child... reversed base and tip: no chain.
    assert!(matches!(
        SerialChain::from_urdf(&text, "l8", "l0"),
        Err(Error::NoChain { .. })
    ));
    // A loop in malformed input (l0's parent made l7) ends with NoChain, not a hang.
    let looped = text.replace(
        "<parent link=\"world\"/><child link=\"l0\"/>",
        "<parent link=\"l7\"/><child link=\"l0\"/>",
    );
    assert!(matches!(
        SerialChain::from_urdf(&looped, "world", "l8"),
        Err(Error::NoChain { .. })
    ));
}

#[test]
fn missing_or_invalid_limits() {
    let no_limit = synthetic_urdf(|i, j| {
        if i == 3 {
            let start = j.find("<limit").unwrap();
            let end = j[start..].find("/>").unwrap() + start + 2;
            format!("{}{}", &j[..start], &j[end..])
        } else {
            j
        }
    });
    assert_eq!(
        chain(&no_limit).unwrap_err(),
        Error::MissingLimit { joint: "j4".into() }
    );
    let negative = synthetic_urdf(|i, j| {
        if i == 0 {
            j.replace("velocity=\"2.62\"", "velocity=\"-1\"")
        } else {
            j
        }
    });
    assert!(matches!(
        chain(&negative),
        Err(Error::InvalidLimit {
            what: "velocity",
            ..
        })
    ));
    let empty = synthetic_urdf(|i, j| {
        if i == 1 {
            j.replace("upper=\"1.8361\"", "upper=\"-1.8361\"")
        } else {
            j
        }
    });
    assert!(matches!(
        chain(&empty),
        Err(Error::InvalidLimit { what: "upper", .. })
    ));
    let infinite = synthetic_urdf(|i, j| {
        if i == 1 {
            j.replace("lower=\"-1.8361\"", "lower=\"-inf\"")
        } else {
            j
        }
    });
    assert!(matches!(
        chain(&infinite),
        Err(Error::InvalidLimit { what: "lower", .. })
    ));
}

#[test]
fn unsupported_joints_axes_and_counts() {
    let prismatic = synthetic_urdf(|i, j| {
        if i == 4 {
            j.replace("revolute", "prismatic")
        } else {
            j
        }
    });
    assert_eq!(
        chain(&prismatic).unwrap_err(),
        Error::UnsupportedJoint {
            joint: "j5".into(),
            kind: "prismatic".into()
        }
    );
    let continuous = synthetic_urdf(|i, j| {
        if i == 4 {
            j.replace("revolute", "continuous")
        } else {
            j
        }
    });
    assert!(matches!(
        chain(&continuous),
        Err(Error::UnsupportedJoint { .. })
    ));
    let fixed = synthetic_urdf(|i, j| {
        if i == 6 {
            j.replace("revolute", "fixed")
        } else {
            j
        }
    });
    assert_eq!(
        chain(&fixed).unwrap_err(),
        Error::WrongJointCount {
            expected: 7,
            found: 6
        }
    );
    let zero_axis = synthetic_urdf(|i, j| {
        if i == 0 {
            j.replace("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 0\"/>")
        } else {
            j
        }
    });
    assert_eq!(
        chain(&zero_axis).unwrap_err(),
        Error::InvalidAxis { joint: "j1".into() }
    );
    let nan_origin = synthetic_urdf(|i, j| {
        if i == 2 {
            j.replace("rpy=\"1.5707963267948966e0 0 0\"", "rpy=\"NaN 0 0\"")
        } else {
            j
        }
    });
    assert!(
        matches!(
            chain(&nan_origin),
            Err(Error::NotFinite { .. }) | Err(Error::Urdf { .. })
        ),
        "{:?}",
        chain(&nan_origin)
    );
}
