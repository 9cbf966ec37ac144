//! [`variables!`]: an FMU's variable table from one list of rows.
//!
//! Each row names a variable's value-reference constant, and for a parameter also the field
//! that holds its value in the FMU's parameter struct; the row's expression builds the
//! [`crate::Variable`] and refers to the row's own value reference as `VR`. The macro numbers
//! the rows (value reference = position, as the layer requires), so that adding a parameter
//! is one row here plus the field of the settings that uses it:
//!
//! ```
//! use fmi2_slave::{variables, Variable};
//! variables! {
//!     /// The parameters of the example, as the master set them.
//!     parameters Parameters {
//!         GAIN gain: Real = Variable::parameter(VR, "gain", 2.0, "1", "Gain").with_min(0.0);
//!         STEPS steps: Integer = Variable::parameter_integer(VR, "steps", 3, "Steps");
//!     }
//!     others {
//!         Y = Variable::output(VR, "y", "m", "Output");
//!     }
//! }
//!
//! fn main() {
//!     assert_eq!((vr::GAIN, vr::STEPS, vr::Y), (0, 1, 2));
//!     assert_eq!(VARIABLES[2].name, "y");
//!     let p = Parameters::from_values(&fmi2_slave::Values::from_start(VARIABLES));
//!     assert_eq!((p.gain, p.steps), (2.0, 3));
//! }
//! ```
//!
//! Invoke it at module level (it defines a module `vr`).
//!
//! It generates `mod vr` (one `Vr` constant per row), `VARIABLES` and the parameter struct
//! with `from_values`, and checks at compile time that each parameter's declared type is its
//! row's.

/// See the [module documentation](crate::table).
#[macro_export]
macro_rules! variables {
    (
        $(#[$pmeta:meta])*
        parameters $params:ident {
            $( $(#[$fmeta:meta])* $pid:ident $pfield:ident : $pty:ident = $prow:expr ; )*
        }
        others {
            $( $(#[$ometa:meta])* $oid:ident = $orow:expr ; )*
        }
    ) => {
        #[allow(non_camel_case_types, clippy::upper_case_acronyms, dead_code)]
        #[repr(u32)]
        enum __Row { $($pid,)* $($oid,)* }

        /// Value references: the position in [`VARIABLES`].
        pub mod vr {
            $( pub const $pid: $crate::Vr = super::__Row::$pid as $crate::Vr; )*
            $( pub const $oid: $crate::Vr = super::__Row::$oid as $crate::Vr; )*
        }

        /// The variable table: parameters first, then the other variables, in row order.
        pub const VARIABLES: &[$crate::Variable] = &[
            $( { #[allow(dead_code)] const VR: $crate::Vr = vr::$pid; $prow }, )*
            $( { #[allow(dead_code)] const VR: $crate::Vr = vr::$oid; $orow }, )*
        ];

        $(#[$pmeta])*
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct $params {
            $( $(#[$fmeta])* pub $pfield: $crate::__param_type!($pty), )*
        }

        impl $params {
            /// The parameters' values in `values`.
            pub fn from_values(values: &$crate::Values) -> Self {
                $params { $( $pfield: $crate::__param_get!($pty, values, vr::$pid), )* }
            }
        }

        $( const _: () = assert!(
            VARIABLES[vr::$pid as usize].ty as u8 == $crate::VarType::$pty as u8,
            concat!("the row of ", stringify!($pid), " is not a ", stringify!($pty), " variable")
        ); )*
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __param_type {
    (Real) => {
        f64
    };
    (Integer) => {
        i32
    };
    (Boolean) => {
        bool
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __param_get {
    (Real, $v:expr, $vr:expr) => {
        $v.r($vr)
    };
    (Integer, $v:expr, $vr:expr) => {
        $v.i($vr)
    };
    (Boolean, $v:expr, $vr:expr) => {
        $v.b($vr)
    };
}
