//! The Bright Pi LED board (Semtech SC620 at I2C address 0x70), generic over
//! `embedded-hal`'s I2C trait; on a Pi through `linux-embedded-hal`.
//!
//! Register 0x00 switches LEDs on and off (a bitmask: IR 0xa5, white 0x5a);
//! 0x01..=0x08 are the dim levels of the eight LEDs (0..=50); 0x09 is the
//! gain (0..=15). The thesis wrote only register 0x00; dim and gain are
//! written only when the configuration sets them.

use embedded_hal::i2c::I2c;

/// The SC620's address on the bus.
pub const BRIGHT_PI_ADDRESS: u8 = 0x70;
/// The on/off register.
pub const REG_ON_OFF: u8 = 0x00;
/// The gain register.
pub const REG_GAIN: u8 = 0x09;
/// The IR LEDs' bits in the on/off register.
pub const IR_MASK: u8 = 0xa5;
/// The white LEDs' bits in the on/off register.
pub const WHITE_MASK: u8 = 0x5a;
/// Highest dim level.
pub const MAX_DIM: u8 = 50;
/// Highest gain.
pub const MAX_GAIN: u8 = 15;

/// Which LEDs are lit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lighting {
    /// Everything off.
    Off,
    /// White LEDs (status light while estimating the pose).
    White,
    /// IR LEDs (while detecting markers).
    Ir,
}

impl Lighting {
    /// The on/off register's value.
    pub fn mask(self) -> u8 {
        match self {
            Lighting::Off => 0x00,
            Lighting::White => WHITE_MASK,
            Lighting::Ir => IR_MASK,
        }
    }
}

/// A failed LED operation.
#[derive(Debug, thiserror::Error)]
pub enum LedError {
    /// The bus write failed.
    #[error("Bright Pi at 0x{address:02x}: writing register 0x{register:02x} failed: {reason}")]
    Bus {
        /// Device address.
        address: u8,
        /// The register.
        register: u8,
        /// The bus's error.
        reason: String,
    },
    /// A value out of the SC620's range.
    #[error("Bright Pi: {what} {value} is out of range 0..={max}")]
    Range {
        /// Which setting.
        what: &'static str,
        /// The value.
        value: u8,
        /// Its maximum.
        max: u8,
    },
    /// The I2C device could not be opened.
    #[error("cannot open I2C bus {path}: {reason} (is I2C enabled and the user in group i2c?)")]
    Open {
        /// Device path.
        path: String,
        /// Why.
        reason: String,
    },
}

/// Anything that can switch a camera's lights.
pub trait Leds: Send {
    /// Switches to `lighting`.
    fn set(&mut self, lighting: Lighting) -> Result<(), LedError>;
}

/// A camera without an LED board (`--leds none`).
#[derive(Debug, Default)]
pub struct NoLeds;

impl Leds for NoLeds {
    fn set(&mut self, _lighting: Lighting) -> Result<(), LedError> {
        Ok(())
    }
}

/// The Bright Pi on any I2C bus.
#[derive(Debug)]
pub struct BrightPi<I> {
    i2c: I,
    address: u8,
}

impl<I: I2c> BrightPi<I> {
    /// The board at the default address 0x70.
    pub fn new(i2c: I) -> Self {
        BrightPi {
            i2c,
            address: BRIGHT_PI_ADDRESS,
        }
    }

    fn write(&mut self, register: u8, value: u8) -> Result<(), LedError> {
        self.i2c
            .write(self.address, &[register, value])
            .map_err(|e| LedError::Bus {
                address: self.address,
                register,
                reason: format!("{e:?}"),
            })
    }

    /// Switches to `lighting` (one write of the on/off register).
    pub fn switch(&mut self, lighting: Lighting) -> Result<(), LedError> {
        self.write(REG_ON_OFF, lighting.mask())
    }

    /// Sets every LED's dim level, 0..=50.
    pub fn set_dim_all(&mut self, level: u8) -> Result<(), LedError> {
        if level > MAX_DIM {
            return Err(LedError::Range {
                what: "dim level",
                value: level,
                max: MAX_DIM,
            });
        }
        for register in 0x01..=0x08 {
            self.write(register, level)?;
        }
        Ok(())
    }

    /// Sets the gain, 0..=15.
    pub fn set_gain(&mut self, gain: u8) -> Result<(), LedError> {
        if gain > MAX_GAIN {
            return Err(LedError::Range {
                what: "gain",
                value: gain,
                max: MAX_GAIN,
            });
        }
        self.write(REG_GAIN, gain)
    }

    /// Gives the bus back.
    pub fn release(self) -> I {
        self.i2c
    }
}

impl<I: I2c + Send> Leds for BrightPi<I> {
    fn set(&mut self, lighting: Lighting) -> Result<(), LedError> {
        self.switch(lighting)
    }
}

/// Opens the Bright Pi on a Linux I2C bus (`/dev/i2c-1` on a Pi), with
/// optional dim level and gain.
pub fn open_bright_pi(
    path: &str,
    dim: Option<u8>,
    gain: Option<u8>,
) -> Result<BrightPi<linux_embedded_hal::I2cdev>, LedError> {
    let bus = linux_embedded_hal::I2cdev::new(path).map_err(|e| LedError::Open {
        path: path.to_string(),
        reason: e.to_string(),
    })?;
    let mut board = BrightPi::new(bus);
    if let Some(level) = dim {
        board.set_dim_all(level)?;
    }
    if let Some(g) = gain {
        board.set_gain(g)?;
    }
    Ok(board)
}

/// Switches the lights off when dropped: whatever way the spotter ends
/// (return, error, signal handled by the main loop), the LEDs go dark.
#[derive(Debug)]
pub struct LightsOffOnDrop<L: Leds> {
    leds: L,
}

impl<L: Leds> LightsOffOnDrop<L> {
    /// Guards `leds`.
    pub fn new(leds: L) -> Self {
        LightsOffOnDrop { leds }
    }

    /// Switches to `lighting`.
    pub fn set(&mut self, lighting: Lighting) -> Result<(), LedError> {
        self.leds.set(lighting)
    }
}

impl<L: Leds> Drop for LightsOffOnDrop<L> {
    fn drop(&mut self) {
        if let Err(e) = self.leds.set(Lighting::Off) {
            tracing::error!(error = %e, "could not switch the LEDs off");
        }
    }
}

impl Leds for Box<dyn Leds> {
    fn set(&mut self, lighting: Lighting) -> Result<(), LedError> {
        (**self).set(lighting)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction};

    #[test]
    fn switching_writes_the_on_off_register() {
        let expected = [
            Transaction::write(0x70, vec![0x00, 0x5a]),
            Transaction::write(0x70, vec![0x00, 0xa5]),
            Transaction::write(0x70, vec![0x00, 0x00]),
        ];
        let mut board = BrightPi::new(Mock::new(&expected));
        board.switch(Lighting::White).unwrap();
        board.switch(Lighting::Ir).unwrap();
        board.switch(Lighting::Off).unwrap();
        board.release().done();
    }

    #[test]
    fn dim_and_gain_write_their_registers_and_check_ranges() {
        let mut expected: Vec<Transaction> = (0x01..=0x08)
            .map(|r| Transaction::write(0x70, vec![r, 50]))
            .collect();
        expected.push(Transaction::write(0x70, vec![0x09, 15]));
        let mut board = BrightPi::new(Mock::new(&expected));
        board.set_dim_all(50).unwrap();
        board.set_gain(15).unwrap();
        assert!(matches!(
            board.set_dim_all(51),
            Err(LedError::Range { value: 51, .. })
        ));
        assert!(matches!(
            board.set_gain(16),
            Err(LedError::Range { value: 16, .. })
        ));
        board.release().done();
    }

    #[test]
    fn the_guard_switches_off_when_dropped() {
        let expected = [
            Transaction::write(0x70, vec![0x00, 0xa5]),
            Transaction::write(0x70, vec![0x00, 0x00]),
        ];
        let mock = Mock::new(&expected);
        let mut check = mock.clone();
        {
            let mut guard = LightsOffOnDrop::new(BrightPi::new(mock));
            guard.set(Lighting::Ir).unwrap();
        }
        check.done();
    }

    #[test]
    fn a_bus_error_names_the_register() {
        let expected = [Transaction::write(0x70, vec![0x00, 0xa5]).with_error(
            embedded_hal::i2c::ErrorKind::NoAcknowledge(
                embedded_hal::i2c::NoAcknowledgeSource::Address,
            ),
        )];
        let mut board = BrightPi::new(Mock::new(&expected));
        let e = board.switch(Lighting::Ir).unwrap_err();
        assert!(e.to_string().contains("register 0x00"), "{e}");
        board.release().done();
    }

    #[test]
    fn a_missing_bus_is_a_clear_error() {
        let Err(e) = open_bright_pi("/dev/i2c-does-not-exist", None, None) else {
            panic!("opened a bus that does not exist");
        };
        assert!(e.to_string().contains("/dev/i2c-does-not-exist"), "{e}");
    }
}
