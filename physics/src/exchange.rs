//! The contract between a subdomain's stages and the other subdomains: migration and halo
//! rebuild, the halo values of the fields later stages read, and global reductions.
//!
//! Every field that crosses a subdomain boundary during a step is a row of [`FIELDS`]: its
//! name (in traces and errors), its message tag, and what it carries. A new halo field is a
//! new row, so the tag, the trace label and the error text cannot drift apart.

use crate::error::ExchangeError;
use crate::subdomain::Subdomain;
use crate::vector::Vector;

/// A field exchanged between neighbours during a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Field {
    DensityAndVelocity,
    Pressure,
    IsphRows,
    Krylov,
    DensityAndPressure,
}

/// What a halo field is: its name, message tag and contents.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FieldInfo {
    pub field: Field,
    pub name: &'static str,
    /// Message tag (below the communication layer's own, see `eisph_runtime::comm`).
    pub tag: u16,
    pub carries: &'static str,
}

/// The halo fields, in [`Field`] order.
pub const FIELDS: [FieldInfo; 5] = [
    FieldInfo {
        field: Field::DensityAndVelocity,
        name: "rho, u*",
        tag: 3,
        carries: "⟨ρ⟩ and u* after density + predict (read by the source term and the correction); ρ and u of the WCSPH half step",
    },
    FieldInfo {
        field: Field::Pressure,
        name: "p",
        tag: 4,
        carries: "p after each sweep (read by the next sweep and the correction), of the ISPH solution and of WCSPH's dummies",
    },
    FieldInfo {
        field: Field::IsphRows,
        name: "isph rows",
        tag: 5,
        carries: "ISPH: which rows are active and the dummies' hydrostatic offsets, once per solve",
    },
    FieldInfo {
        field: Field::Krylov,
        name: "krylov",
        tag: 6,
        carries: "ISPH: the BiCGStab vector the operator is applied to (x, p̂, ŝ)",
    },
    FieldInfo {
        field: Field::DensityAndPressure,
        name: "rho, p",
        tag: 7,
        carries: "⟨ρ⟩ and the first sweep's p after the two-pass step's density + source + sweep (read by the next sweep and the correction)",
    },
];

impl Field {
    pub fn info(self) -> &'static FieldInfo {
        &FIELDS[self as usize]
    }

    pub fn name(self) -> &'static str {
        self.info().name
    }

    pub fn tag(self) -> u16 {
        self.info().tag
    }
}

/// How a subdomain talks to the others. Implemented by the rank layer; [`Local`] is the
/// single subdomain.
pub trait Exchange<const D: usize> {
    /// Whether there are neighbours at all (false: no halo tasks, no packing).
    fn has_halo(&self) -> bool;
    /// Whether this subdomain owns a particle at `x` (where an inlet makes its particles).
    fn owns(&self, x: Vector<D>) -> bool;
    /// Moves owned particles that left the subdomain to their owners, sorts the owned
    /// particles ([`Subdomain::sort_owned`]) and attaches the new halo
    /// ([`Subdomain::attach_halo`]).
    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), ExchangeError>;
    /// Sends the border values of `field` (`border[k]` is owned particle
    /// `n_interior + k`) and fills `halo` (`halo[k]` is stored particle `n_owned + k`).
    fn exchange_f64(&mut self, field: Field, border: &[f64], halo: &mut [f64]) -> Result<(), ExchangeError>;
    /// ⟨ρ⟩ and u* together, in one message per neighbour (they come from one pass).
    fn exchange_density_velocity(
        &mut self,
        rho_border: &[f64],
        vel_border: &[Vector<D>],
        rho_halo: &mut [f64],
        vel_halo: &mut [Vector<D>],
    ) -> Result<(), ExchangeError>;
    /// ⟨ρ⟩ and p together, in one message per neighbour (the two-pass step's first pass,
    /// [`crate::fused`]).
    fn exchange_density_pressure(
        &mut self,
        rho_border: &[f64],
        p_border: &[f64],
        rho_halo: &mut [f64],
        p_halo: &mut [f64],
    ) -> Result<(), ExchangeError>;
    /// Element-wise maximum over all subdomains (order independent, so deterministic).
    fn max(&mut self, values: &mut [f64]) -> Result<(), ExchangeError>;
    /// Element-wise sum over all subdomains in rank order (diagnostics only).
    fn sum(&mut self, values: &mut [f64]) -> Result<(), ExchangeError>;
    /// Element-wise integer sum over all subdomains: exact, so order independent (for
    /// reproducible dot products).
    fn sum_i128(&mut self, values: &mut [i128]) -> Result<(), ExchangeError>;
}

/// The single subdomain: no neighbours, reductions are identities.
#[derive(Clone, Copy, Debug, Default)]
pub struct Local;

impl<const D: usize> Exchange<D> for Local {
    fn has_halo(&self) -> bool {
        false
    }
    fn owns(&self, _: Vector<D>) -> bool {
        true
    }
    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), ExchangeError> {
        sub.sort_owned();
        Ok(())
    }
    fn exchange_f64(&mut self, _: Field, _: &[f64], _: &mut [f64]) -> Result<(), ExchangeError> {
        Ok(())
    }
    fn exchange_density_velocity(
        &mut self,
        _: &[f64],
        _: &[Vector<D>],
        _: &mut [f64],
        _: &mut [Vector<D>],
    ) -> Result<(), ExchangeError> {
        Ok(())
    }
    fn exchange_density_pressure(
        &mut self,
        _: &[f64],
        _: &[f64],
        _: &mut [f64],
        _: &mut [f64],
    ) -> Result<(), ExchangeError> {
        Ok(())
    }
    fn max(&mut self, _: &mut [f64]) -> Result<(), ExchangeError> {
        Ok(())
    }
    fn sum(&mut self, _: &mut [f64]) -> Result<(), ExchangeError> {
        Ok(())
    }
    fn sum_i128(&mut self, _: &mut [i128]) -> Result<(), ExchangeError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_table_is_in_enum_order_with_distinct_tags() {
        for (k, info) in FIELDS.iter().enumerate() {
            assert_eq!(info.field as usize, k);
            assert_eq!(info.field.tag(), info.tag);
        }
        let mut tags: Vec<u16> = FIELDS.iter().map(|f| f.tag).collect();
        tags.sort();
        tags.dedup();
        assert_eq!(tags.len(), FIELDS.len());
    }
}
