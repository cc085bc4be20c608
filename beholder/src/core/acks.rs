//! Commands acknowledged: the last one's id, whether the beholder refused
//! it and why, and the ids of the commands the core sends itself.

/// A command the beholder refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct Refused {
    pub(super) command_id: u32,
    pub(super) why: String,
    /// A Status carried `why` in its message.
    pub(super) said: bool,
}

/// What the core keeps of the commands.
#[derive(Debug)]
pub(super) struct Acks {
    /// The last command acknowledged.
    pub(super) acked: Option<u32>,
    /// Why the command being handled is refused, set while handling it.
    refusal: Option<String>,
    /// The last acknowledged command, if the beholder refused it: its id
    /// (every Status acknowledging it says `refused_command`), why, and
    /// whether a Status said why (the first one does, in its message).
    pub(super) refused: Option<Refused>,
    /// Ids of the commands the core itself sends (counting down from the top).
    next_own_command_id: u32,
}

impl Default for Acks {
    fn default() -> Acks {
        Acks {
            acked: None,
            refusal: None,
            refused: None,
            next_own_command_id: u32::MAX,
        }
    }
}

impl Acks {
    /// The command being handled cannot be carried out, for `why`.
    pub(super) fn refuse(&mut self, why: String) {
        self.refusal = Some(why);
    }

    /// Command `command_id` was handled: acknowledged, refused if
    /// [`Acks::refuse`] was called while handling it.
    pub(super) fn acknowledged(&mut self, command_id: u32) {
        self.acked = Some(command_id);
        self.refused = self.refusal.take().map(|why| Refused {
            command_id,
            why,
            said: false,
        });
    }

    /// An id for a command the core sends itself.
    pub(super) fn own_command_id(&mut self) -> u32 {
        let id = self.next_own_command_id;
        self.next_own_command_id = id.wrapping_sub(1);
        id
    }
}
